"""The ROS-free core: the arm model, the desired impedance, the task, the four laws, the
controller that runs them, the parameter declarations and profiles. Imports numpy, PyYAML and
the standard library only (the import-linter contract in `.importlinter` keeps it so)."""
