# gtp design checks for GitHub Actions. Copy to .github/workflows/gtp-check.yml.
#
# Every push and pull request that touches a design runs `gtp check` on the design files: the job
# fails when a requirement no longer holds (e.g. a design loses its robustness margin), the JUnit
# report shows which requirement failed with the measured and the required value, and the
# markdown summary lands on the run page and as a pull-request comment.
#
# Two equivalent jobs; keep the one that suits you:
#   check-pip        installs gtp with pip (set GTP_PIP_SPEC to where you host gtp)
#   check-container  runs the gtp image (set GTP_IMAGE to your registry's tag)
name: gtp check

on:
  push:
    paths: ["examples/**/*.json", "designs/**"]
  pull_request:
    paths: ["examples/**/*.json", "designs/**"]

env:
  GTP_DESIGNS: "examples/*.json"  # your design files (JSON or YAML)
  GTP_PIP_SPEC: "gtp @ git+https://github.com/your-org/gtp@v0.1.0"
  GTP_IMAGE: "ghcr.io/your-org/gtp:0.1.0"

permissions:
  contents: read
  checks: write          # JUnit annotations
  pull-requests: write   # the summary comment

jobs:
  check-pip:
    runs-on: ubuntu-latest
    steps:
      - uses: actions/checkout@v4
      - uses: actions/setup-python@v5
        with:
          python-version: "3.11"
          cache: pip
      - name: Install gtp
        run: pip install "$GTP_PIP_SPEC"
      - name: Check design requirements
        run: gtp check $GTP_DESIGNS --junit gtp-report.xml --markdown gtp-summary.md
      - name: Summary on the run page
        if: always()
        run: test -f gtp-summary.md && cat gtp-summary.md >> "$GITHUB_STEP_SUMMARY" || true
      - name: JUnit report
        if: always()
        uses: mikepenz/action-junit-report@v4
        with:
          report_paths: gtp-report.xml
          check_name: gtp check (pip)
      - name: Pull-request comment
        if: always() && github.event_name == 'pull_request'
        uses: marocchino/sticky-pull-request-comment@v2
        with:
          header: gtp-check
          path: gtp-summary.md

  check-container:
    runs-on: ubuntu-latest
    steps:
      - uses: actions/checkout@v4
      - name: Check design requirements (container)
        # The image runs as uid 10001; run as the runner's user so the reports can be written.
        run: >
          docker run --rm --user "$(id -u):$(id -g)" -v "$PWD:/work" -w /work "$GTP_IMAGE"
          gtp check $GTP_DESIGNS --junit gtp-report.xml --markdown gtp-summary.md
      - name: JUnit report
        if: always()
        uses: mikepenz/action-junit-report@v4
        with:
          report_paths: gtp-report.xml
          check_name: gtp check (container)
