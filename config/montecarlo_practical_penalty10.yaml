# Study override (issue 5 comparison): herding slack priced at 10 instead of 1e3.
# Use after the speed-limited file: --config config/montecarlo_speed_limited.yaml --config THIS
practical: {slack_penalty: 10.0}
