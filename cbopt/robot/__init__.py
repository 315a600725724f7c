"""Non-ideal agents: saturation, bearing noise, mismatch, delay, speeds.

`RobotModel` describes them; `cbopt.simulate.simulate` takes one as its
``robot`` keyword. The Functions are built by `cbopt.robot.functions` from the
one statement of the CB law, the runs integrated by `cbopt.robot.run`.
"""

from .model import RobotModel as RobotModel
from .model import RobotModelError as RobotModelError

__all__ = ["RobotModel", "RobotModelError"]
