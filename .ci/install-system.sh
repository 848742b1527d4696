#!/usr/bin/env bash
# System packages the tests need (called by .ci/run when present).
set -euo pipefail
bash "$(dirname "$0")/install-chromium.sh"
