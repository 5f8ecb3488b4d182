# The nominal plant in every run.
name: none
enabled: false
spread: std
scale: 0.5
