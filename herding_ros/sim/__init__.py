"""The sampled-data arena loop shared by herding_sim, tests and studies; scenarios."""
