#!/usr/bin/env bash
# Headless Chromium for tests/test_browser.py (Debian's package; software WebGL via SwiftShader).
set -euo pipefail
command -v chromium || (apt-get update && apt-get install -y chromium)
