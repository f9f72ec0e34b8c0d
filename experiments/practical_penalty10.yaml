# Herding slack priced at 10 instead of 1e3. Stack after experiments/speed_limited.yaml.
practical: {slack_penalty: 10.0}
