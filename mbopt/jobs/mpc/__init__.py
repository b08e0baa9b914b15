"""``mbopt mpc``: the MPC job of model A (linear MPC with actuators, NMPC and RTI of the
leg stiffnesses): its scenario file (:mod:`~mbopt.jobs.mpc.scenario`) and its runner and
results (:mod:`~mbopt.jobs.mpc.run`), on the MPC library :mod:`mbopt.mpc`."""
