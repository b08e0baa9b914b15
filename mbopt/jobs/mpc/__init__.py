"""``mbopt mpc``: the MPC job of model A (linear MPC with actuators, NMPC and RTI of the
leg stiffnesses): its scenario file (:mod:`~mbopt.jobs.mpc.scenario`, typed tables in
:mod:`~mbopt.jobs.mpc.tables`), the controllers and plants it builds
(:mod:`~mbopt.jobs.mpc.build`), its runner (:mod:`~mbopt.jobs.mpc.run`) and results
(:mod:`~mbopt.jobs.mpc.result`), on the MPC library :mod:`mbopt.mpc`."""
