"""Monte Carlo studies: families, tasks, backends, results, tables, the planning oracle."""
