"""State and parameter estimators, one per module.

:mod:`~mbopt.estimation.kalman` (Kalman filter, sensor rows),
:mod:`~mbopt.estimation.mhe` (nonlinear moving-horizon estimation of states and
constant parameters), :mod:`~mbopt.estimation.mhe_linear` (closed-form linear MHE
windows), :mod:`~mbopt.estimation.output_feedback` (output feedback of the linear
model-A MPC), :mod:`~mbopt.estimation.loop` (the estimators of the nonlinear MPC loop),
:mod:`~mbopt.estimation.online` and :mod:`~mbopt.estimation.online_result` (online
identification of a changing substrate, model C).
"""
