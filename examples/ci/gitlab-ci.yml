# gtp design checks for GitLab CI. Copy into .gitlab-ci.yml (or `include:` this file).
#
# Merge requests and pushes that touch a design run `gtp check`: the job fails when a requirement
# no longer holds (e.g. a design loses its robustness margin); GitLab shows the JUnit report in the
# merge request's test summary (which requirement, measured vs required value), and the markdown
# summary is kept as an artifact.
#
# Two equivalent jobs; keep the one that suits you:
#   gtp-check            installs gtp with pip (set GTP_PIP_SPEC to where you host gtp)
#   gtp-check-container  runs the gtp image (set GTP_IMAGE to your registry's tag)

variables:
  GTP_DESIGNS: "examples/*.json"  # your design files (JSON or YAML)
  GTP_PIP_SPEC: "gtp @ git+https://gitlab.com/your-group/gtp.git@v0.1.0"
  GTP_IMAGE: "registry.gitlab.com/your-group/gtp:0.1.0"

.gtp-check:
  stage: test
  rules:
    - changes: ["examples/**/*.json", "designs/**/*"]
  artifacts:
    when: always
    reports:
      junit: gtp-report.xml
    paths: [gtp-report.xml, gtp-summary.md]
    expire_in: 30 days

gtp-check:
  extends: .gtp-check
  image: python:3.11-slim
  cache:
    paths: [.cache/pip]
  variables:
    PIP_CACHE_DIR: "$CI_PROJECT_DIR/.cache/pip"
  script:
    - pip install "$GTP_PIP_SPEC"
    - gtp check $GTP_DESIGNS --junit gtp-report.xml --markdown gtp-summary.md

gtp-check-container:
  extends: .gtp-check
  image:
    name: "$GTP_IMAGE"
    entrypoint: [""]
    # The image runs as uid 10001; the runner's checkout is usually not writable by it.
    docker:
      user: root
  script:
    - gtp check $GTP_DESIGNS --junit gtp-report.xml --markdown gtp-summary.md
