"""What the stages learn with: Neural Gas, the papers' probability tables, the two controllers."""
