"""Car-following runs (``system: ba|acc``): the core trainer with the native VecEnv's world."""
