"""The mission state's parts (the task forest, the governed blackboard, the world belief, the clock and the books)
and the State that composes them."""
