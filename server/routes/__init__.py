"""One router per resource: health, the live robot, stored grid examples."""
