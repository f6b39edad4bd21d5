"""The engine simulator (plant, controller, scenarios), the simulator ECU and the benchmarks."""
