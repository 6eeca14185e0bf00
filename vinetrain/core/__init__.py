"""Foundations every stage uses: errors, settings, files, progress, parallel work, devices, metrics,
overlays and the paper's figures."""
