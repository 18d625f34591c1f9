"""The paper's experiment end to end (sections 5.3, 5.4 and 6), through the graph or headless."""
