"""Direct policy search on the batch MC engine: population evaluation, CMA-ES and evolution strategies."""
