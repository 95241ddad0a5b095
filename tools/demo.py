"""make demo: placeholder until the simulator lands (issue 2)."""
print("demo: the simulator is not built yet")
