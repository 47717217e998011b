"""Command-line tools: start the stack, run a scenario, record, analyse and plot."""
