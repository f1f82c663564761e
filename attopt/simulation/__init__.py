"""Closed-loop simulation: truth, navigation, controllers, allocation and hardware in the loop.

Flow: a closed-loop scenario YAML (:mod:`attopt.scenario.schema`, documented in
``docs/scenario-schema.md``) -> :func:`attopt.scenario.loader.load_any_scenario` ->
:class:`~attopt.simulation.build.SimulationScenario` -> :func:`~attopt.simulation.run.simulate`
-> :class:`~attopt.simulation.loop.SimulationRun` -> ``save(dir)`` (histories, summary, plots).
The command line is ``attopt simulate FILE --out DIR``.

Modules
-------
truth        compiled RK4 fold over a control period, quaternion renormalisation policy
hardware     delay, quantisation, failure, saturation, hold, thruster PWM/PWPF
controllers  the Controller interface, guidance, mrpFeedback PD/PID, B-dot, dumping, tracking
nmpc         adapter of :class:`attopt.mpc.nmpc.NMPC` to the Controller interface
navigation   perfect knowledge, or gyro + sensors + MEKF
loop         the loop itself and the run record (``SimulationRun.save(dir)``)
fastpath     the periods with a closed-form loop body compiled in chunks (PD + wheels + QP)
build        scenario file -> plant, controllers, navigation, hardware
run          simulate(), summary and outputs
"""
