"""Marco Polo bringup: what composes the stages (launcher, runner, recorder, reports)."""
