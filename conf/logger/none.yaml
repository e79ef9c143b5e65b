# no logger: metrics.json and the checkpoints only
{}
