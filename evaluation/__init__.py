"""Offline evaluation drivers, for tests and benchmarks: the fire chain and DACLE's loop in simulated time
without a blackboard, known motions applied to real photographs, thermal scenes from real radiometric
frames, the agreement of overlapping real photos on the ground. The top of the import graph: it may use
every package (the simulator among them); nothing the system runs imports it."""
