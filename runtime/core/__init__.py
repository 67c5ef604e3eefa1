"""What every other part of sbtwr stands on: generated artifacts, layouts, schema, errors,
defaults, C builds."""
