"""Running a scenario: wiring its blocks, simulating, saving and judging the run.

:mod:`.diagram` is the one place that wires blocks into the closed loop (the balance's sensors and
estimators through :mod:`.balance`); :mod:`.simulate` runs it with Drake's Simulator under the run
guard and the signal handlers; :mod:`.results` holds a run's logged signals and reads and writes
them in run folders (:mod:`.run_folder`, :mod:`.dense_log`); :mod:`.health` is the verdict on a
finished run, a step after the run loop. Imports the scenario, the systems and the model only.
"""
