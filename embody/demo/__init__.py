"""The embedded demo: ``run`` (``embody demo``), its bundled ``assets`` (speech and model), the demo
model's ``training`` and its tie-to-speech ``eval``. Nothing here is needed by a robot or a lab's model."""
