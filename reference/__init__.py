"""PyTorch reference of the deep-predictive-learning models SARNN, HSARNN, SARNNST and HSARNNST."""
