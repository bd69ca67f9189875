"""taskfn: design toolkit for robot control with disparate multiple sensors.

Implements the task-function method of Malis, Morel & Chaumette, "Robot
Control Using Disparate Multiple Sensors" (IJRR 2001): per-sensor task
functions combined by the block pseudo-inverse (eq. 5), the control law
v_r = -λ ê (eq. 10) and the per-subsystem positivity conditions (eq. 13-17,
26-27).
"""

__version__ = "0.1.0"
