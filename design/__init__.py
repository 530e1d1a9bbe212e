"""Design stage: CMA-ES inverse design of tubes and input pulse for target responses."""
