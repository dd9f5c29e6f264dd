"""The methods' names (``plan.Method``: the paper's four, Section IV and Table II, and ours beside them) and
the robot problem's couplings (``tasks.robot.RobotTask``), apart from the planning code so that the command
line knows them without importing Pinocchio."""

METHODS = ("std", "warm", "imitation", "combined")  # the paper's (Table II)
ROBUST = "robust"  # ours: combined raced against std's cold start (plan.Method)
ALL_METHODS = METHODS + (ROBUST,)
COUPLINGS = ("penalty", "contact")  # the paper's free force F' and spring-damper; the closed chain (pinsts.contact)
