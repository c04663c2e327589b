"""Studies of the paper's shape: experiment files, sweeps over them, and their analysis."""
