"""The ROS-free core: the arm model, the desired impedance, the task, the four laws, the
controller that runs them, the parameter declarations and profiles. Imports numpy, PyYAML and
the standard library only, and pinocchio in `core.robot` (any serial arm from its URDF); the
import-linter contract in `.importlinter` keeps ROS out of it."""
