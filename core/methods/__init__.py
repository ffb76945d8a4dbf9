"""Fill methods; importing a module registers it in ``core.fill.METHODS``."""
