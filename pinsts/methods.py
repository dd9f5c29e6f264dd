"""The methods' names (``plan.Method``), apart from the planning code so that the command line knows them
without importing Pinocchio: the paper's four (Section IV, Table II) and ours beside them."""

METHODS = ("std", "warm", "imitation", "combined")  # the paper's (Table II)
ROBUST = "robust"  # ours: combined raced against std's cold start (plan.Method)
ALL_METHODS = METHODS + (ROBUST,)
