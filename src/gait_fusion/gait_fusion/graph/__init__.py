"""gait_graph: starts and supervises the node graph for a configuration."""
