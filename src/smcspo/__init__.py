"""smcspo: sliding mode control with sliding perturbation observer for bilateral teleoperation."""
__version__ = "0.1.0"
