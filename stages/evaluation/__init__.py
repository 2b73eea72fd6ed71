"""How the evaluate stage measures imitation: splits, refits, metrics, rollouts, the report."""
