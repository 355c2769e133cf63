"""The mission state's parts: the task forest, the governed blackboard, the world belief, and the State that composes them."""
