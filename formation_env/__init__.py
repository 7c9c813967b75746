"""formation_env: formation keeping among obstacles, with a Nash-game reference controller."""
