"""Drive it yourself: keyboard and gamepad input (``controls``), the HUD (``hud``), recordings
that replay exactly (``recording``), the ``hmpc play`` / ``hmpc replay`` commands (``commands``)
and behaviour cloning from recordings (``bc``). Nothing heavy is imported here."""
