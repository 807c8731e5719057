"""The example graphs that ship with curveflow (package data of ``curveflow.examples``;
``curveflow examples DIR`` copies them out)."""
