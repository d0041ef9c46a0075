# The paper's Section 6 scenario with one block changed: the drive controller is the PID of
# my_pid.py, a file outside the package. Everything this file does not name keeps the
# paper's value (the dataclass defaults are the paper's scenario).
plugins: [my_pid.py]          # imported before the rest is read: registers !MyPidConfig
name: custom_pid
controller: !MyPidConfig
  ki: 100.0                   # N m/(rad s) on every drive; kp, kd: the paper's
