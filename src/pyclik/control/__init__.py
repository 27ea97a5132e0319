"""Hard joint constraints: the per-step velocity box, the SNS solver and the QP route."""
