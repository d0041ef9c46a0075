# The paper's Section 6 experiment (paper_section6) on the fast path: the same blocks, gains,
# wind and 100 Hz tension and reference samples; only the integrator and the log period differ.
#
# Radau3 (implicit, third order) at a fixed 10-ms step, aligned with the 100 Hz tension and
# reference samples and the 10-ms logging, so no step is cut short. It FILTERS the wire mode's
# settling transient: the body rings on its wires at ~1350 rad/s (a period of 4.6 ms) for the
# first ~0.3 s, and a 10-ms implicit step damps that ringing instead of resolving it (nor can
# 10-ms samples show it). Tracking after the transient matches a tight RK5 run; the README's
# benchmark table gives the accuracy figures. For the wire mode itself, use paper_section6.
name: paper_section6_fast
log_period: 0.01               # one sample per step: every sample is a step end
simulator_config:
  integration_scheme: radau3
  max_step_size: 0.01          # = tension.period = reference_period
  use_error_control: false
