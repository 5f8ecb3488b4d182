# The literal reading of "covariance of 50% of the nominal value": variance = 0.5·nominal.
name: variance
enabled: true
spread: variance
scale: 0.5
