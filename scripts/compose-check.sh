#!/usr/bin/env bash
# The containers for real: build the image offline and run compose.yaml's three profiles in
# Docker, checking what each one writes. What .ci/run does after the tests; docs/deploy.md.
#
#   bash scripts/compose-check.sh               # everything below
#   bash scripts/compose-check.sh --build-only  # only steps 1-4: the image, offline
#
#  1. Docker: installs docker.io, docker-compose (and debootstrap) with apt-get when missing;
#     starts dockerd when none answers, and stops that one (only that one) on any exit.
#  2. The base image ACS_BASE_IMAGE (default acs-base:bookworm): kept when the engine has it;
#     otherwise made from Debian packages (debootstrap --variant=minbase with python3 and
#     python3-venv, then docker import), or pulled when ACS_BASE_IMAGE names another image.
#     Its python3 must satisfy pyproject's requires-python.
#  3. ./wheelhouse (git-ignored): the runtime section of constraints.txt as wheels, torch as
#     its CPU build, made with pip on this host (whose Python must be the base's version);
#     kept while constraints.txt and that version are unchanged (hash in wheelhouse/.stamp).
#  4. The image acs-gateway:latest, built with `docker build --network none` (the legacy
#     builder) from the base and the wheelhouse: nothing is fetched during the build.
#  5. `up` of the main profile until the evaluator is done (its report must have the episodes
#     compose.yaml asks for; acs-replay --verify must pass on the recording), a short train
#     profile (a checkpoint with updates), the eval profile on that checkpoint (its report
#     must have ACS_EVAL_EPISODES episodes); `down` after each, and at the end no container
#     or network of the project may be left. The image's default user must not be root, and
#     every file the services wrote must belong to ACS_UID (the host user; 1000 when that is
#     root), as whom compose.yaml runs them.
# The services write to build/compose-check/runs (ACS_RUNS_DIR, mounted at /app/runs), never
# to ./runs. Build time, image size and run times are printed at the end; any failure exits
# non-zero with the reason and the tail of the step's log (all logs: build/compose-check/).
#
# Environment: ACS_BASE_IMAGE (e.g. python:3.11-slim where a registry is reachable),
# ACS_DEBIAN_MIRROR (default: the Debian mirror of the host's apt sources), ACS_DOCKER (the
# docker client; default /usr/bin/docker, the Debian one, when it exists), ACS_COMPOSE (e.g.
# "docker-compose"; default: `docker compose` when the client has it, else docker-compose),
# PYTHON (the pip that builds the wheelhouse; default .venv/bin/python, else python3).
set -euo pipefail
cd "$(dirname "$0")/.."

BUILD_ONLY=0
case "${1:-}" in
  "") ;;
  --build-only) BUILD_ONLY=1 ;;
  -h|--help) sed -n '2,/^set -euo/p' "$0" | sed '$d; s/^# \{0,1\}//'; exit 0 ;;
  *) echo "compose-check: unknown argument $1 (--build-only, --help)" >&2; exit 2 ;;
esac

IMAGE=acs-gateway:latest          # the image: of compose.yaml
DEPS_IMAGE=acs-gateway-deps:latest  # the Dockerfile's deps stage, kept as the build cache
BASE=${ACS_BASE_IMAGE:-acs-base:bookworm}
SUITE=bookworm                    # Debian release of the made base (Python 3.11)
WORK=build/compose-check
RUNS=$WORK/runs
WHEELS=wheelhouse
PROJECT=$(sed -n 's/^COMPOSE_PROJECT_NAME=//p' .env)
MAIN_TIMEOUT=600 TRAIN_TIMEOUT=420 EVAL_TIMEOUT=420 BUILD_TIMEOUT=1800
mkdir -p "$WORK"
unset COMPOSE_PROFILES COMPOSE_FILE COMPOSE_PROJECT_NAME  # .env decides, as for a user

say() { printf 'compose-check: %s\n' "$*"; }
fail() { printf 'compose-check: FAILED: %s\n' "$*" >&2; exit 1; }
clock() { date +%s.%N; }
since() { awk -v a="$1" -v b="$(clock)" 'BEGIN { printf "%.1f", b - a }'; }
START=$(clock)

# -- cleanup: only what this run started ------------------------------------------------------
DOCKERD_PID="" ROOTFS_MOUNT="" PROJECT_UP=0
cleanup() {
  local rc=$?
  trap - EXIT INT TERM
  case $rc in 130|143) say "interrupted: cleaning up" >&2 ;; esac
  if [ -n "$CHILD" ] && kill -0 "$CHILD" 2>/dev/null; then  # interrupted: end the step
    kill -TERM "$CHILD" 2>/dev/null || true
    wait "$CHILD" 2>/dev/null || true
  fi
  if [ "$PROJECT_UP" = 1 ]; then
    "${DOWN[@]}" >/dev/null 2>&1 || say "warning: compose down failed during cleanup"
  fi
  if [ -n "$ROOTFS_MOUNT" ]; then umount "$ROOTFS_MOUNT" 2>/dev/null || true; fi
  if [ -n "$DOCKERD_PID" ] && kill -0 "$DOCKERD_PID" 2>/dev/null; then
    say "stopping the dockerd this run started (pid $DOCKERD_PID)"
    kill -TERM "$DOCKERD_PID" 2>/dev/null || true
    local deadline=$((SECONDS + 30))
    while kill -0 "$DOCKERD_PID" 2>/dev/null && [ $SECONDS -lt $deadline ]; do sleep 0.2; done
    kill -KILL "$DOCKERD_PID" 2>/dev/null || true
  fi
  exit "$rc"
}
trap cleanup EXIT
trap 'exit 130' INT
trap 'exit 143' TERM

# Run "$@" with a time limit, output to $WORK/NAME.log; on failure show its tail and fail.
# It runs in the background and is waited for, so that a signal to this script is handled at
# once (cleanup then ends it) rather than after the command.
CHILD=""
logged() {
  local name=$1 limit=$2 rc=0
  shift 2
  timeout "$limit" "$@" >"$WORK/$name.log" 2>&1 &
  CHILD=$!
  wait "$CHILD" || rc=$?
  CHILD=""
  if [ "$rc" != 0 ]; then
    tail -n 60 "$WORK/$name.log" >&2 || true
    [ -z "${HINT:-}" ] || say "$HINT" >&2
    [ "$rc" = 124 ] && fail "$name: timed out after $limit s (log: $WORK/$name.log)"
    fail "$name: exit status $rc (log: $WORK/$name.log)"
  fi
}

# Poll CONDITION (a command) every 0.2 s until it succeeds or LIMIT seconds pass.
wait_for() {
  local limit=$1 what=$2 deadline=$((SECONDS + $1))
  shift 2
  until "$@" >/dev/null 2>&1; do
    [ $SECONDS -lt $deadline ] || fail "$what: not within $limit s"
    sleep 0.2
  done
}

APT_S=0
apt_install() {
  [ "$(id -u)" = 0 ] || fail "$* missing: install them (apt-get install $*) or run as root"
  command -v apt-get >/dev/null || fail "$* missing, and there is no apt-get to install them"
  local t
  t=$(clock)
  say "installing $* (apt-get; log: $WORK/apt.log)"
  logged apt-update 600 apt-get update
  DEBIAN_FRONTEND=noninteractive logged apt 900 apt-get install -y "$@"
  APT_S=$(since "$t")
}

# -- 1. Docker engine, client and compose -----------------------------------------------------
pick_docker() {
  if [ -n "${ACS_DOCKER:-}" ]; then DOCKER=$ACS_DOCKER
  elif [ -x /usr/bin/docker ]; then DOCKER=/usr/bin/docker
  else DOCKER=$(command -v docker || true); fi
}
pick_docker
docker_up() { [ -n "$DOCKER" ] && "$DOCKER" info; }
# What is missing, installed in one go: the engine (unless one answers already), compose
# (unless the client has `docker compose`), debootstrap (unless another base is named).
missing=()
if ! docker_up >/dev/null 2>&1 && { ! command -v dockerd >/dev/null || [ -z "$DOCKER" ]; }; then
  missing+=(docker.io)
fi
if [ -z "${ACS_COMPOSE:-}" ] && ! command -v docker-compose >/dev/null \
    && ! { [ -n "$DOCKER" ] && "$DOCKER" compose version >/dev/null 2>&1; }; then
  missing+=(docker-compose)
fi
if [ -z "${ACS_BASE_IMAGE:-}" ] && ! command -v debootstrap >/dev/null \
    && [ ! -x /usr/sbin/debootstrap ]; then
  missing+=(debootstrap)
fi
if [ "${#missing[@]}" -gt 0 ]; then apt_install "${missing[@]}"; pick_docker; fi
if ! docker_up >/dev/null 2>&1; then
  if pgrep -x dockerd >/dev/null 2>&1; then
    fail "a dockerd runs but ${DOCKER:-docker} cannot reach it (permissions? DOCKER_HOST?)"
  fi
  [ "$(id -u)" = 0 ] || fail "no Docker engine answers, and only root can start dockerd here"
  command -v dockerd >/dev/null || fail "no dockerd to start"
  say "starting dockerd (log: $WORK/dockerd.log)"
  # In a session of its own: a signal to this script's process group must not reach it
  # before cleanup has taken the project down.
  setsid dockerd >"$WORK/dockerd.log" 2>&1 &
  DOCKERD_PID=$!
  dockerd_ready() { kill -0 "$DOCKERD_PID" || return 0; docker_up; }
  wait_for 60 "dockerd to answer" dockerd_ready
  kill -0 "$DOCKERD_PID" 2>/dev/null || { tail -n 30 "$WORK/dockerd.log" >&2; fail "dockerd exited"; }
fi
if [ -n "${ACS_COMPOSE:-}" ]; then read -ra COMPOSE <<<"$ACS_COMPOSE"
elif "$DOCKER" compose version >/dev/null 2>&1; then COMPOSE=("$DOCKER" compose)
else COMPOSE=(docker-compose); fi
ENGINE=$("$DOCKER" version --format '{{.Server.Version}}')
say "engine $ENGINE, client $DOCKER, compose: ${COMPOSE[*]} ($("${COMPOSE[@]}" version --short))"

# -- 2. The base image ------------------------------------------------------------------------
debian_mirror() {
  grep -hsE '^(URIs:|deb )' /etc/apt/sources.list /etc/apt/sources.list.d/*.list \
      /etc/apt/sources.list.d/*.sources | grep -v -- -security \
    | grep -oE '(https?|file)://[^ ]*/debian/?( |$)' | head -n 1 | tr -d ' '
}
make_base() {
  command -v debootstrap >/dev/null || [ -x /usr/sbin/debootstrap ] || fail "no debootstrap"
  local mirror=${ACS_DEBIAN_MIRROR:-$(debian_mirror)}
  mirror=${mirror:-http://deb.debian.org/debian}
  local root=$WORK/rootfs
  rm -rf "$root" && mkdir -p "$root"
  # dpkg syncs every file; on a tmpfs that costs nothing (half the time on a slow disk).
  if mount -t tmpfs -o size=3g,mode=755 acs-rootfs "$root" 2>/dev/null; then ROOTFS_MOUNT=$root; fi
  say "making $BASE: debootstrap $SUITE from $mirror (log: $WORK/debootstrap.log)"
  logged debootstrap 1200 debootstrap --variant=minbase --include=python3,python3-venv \
    "$SUITE" "$root/fs" "$mirror"
  rm -rf "$root"/fs/var/cache/apt/archives/*.deb "$root"/fs/var/lib/apt/lists/* \
    "$root"/fs/usr/share/man/* "$root"/fs/usr/share/locale/*
  find "$root/fs/usr/share/doc" -type f ! -name copyright -delete
  tar --numeric-owner -C "$root/fs" -c . | "$DOCKER" import \
    --change 'ENV PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin' \
    --change 'ENV LANG=C.UTF-8' --change 'CMD ["python3"]' - "$BASE" >/dev/null
  if [ -n "$ROOTFS_MOUNT" ]; then umount "$ROOTFS_MOUNT"; ROOTFS_MOUNT=""; fi
  rm -rf "$root"
}
T=$(clock) BASE_NOTE=cached
if ! "$DOCKER" image inspect "$BASE" >/dev/null 2>&1; then
  if [ -n "${ACS_BASE_IMAGE:-}" ]; then logged pull 600 "$DOCKER" pull "$BASE"
  else make_base; fi
  BASE_NOTE="made in $(since "$T") s"
fi
NEED=$(sed -n 's/^requires-python *= *"\(.*\)"/\1/p' pyproject.toml)
[[ "$NEED" =~ ^\>=([0-9]+)\.([0-9]+) ]] || fail "cannot read requires-python ($NEED) of pyproject.toml"
BASE_PY=$("$DOCKER" run --rm --network none "$BASE" python3 -c \
  'import sys, venv, ensurepip; print("%d.%d" % sys.version_info[:2])') \
  || fail "$BASE has no python3 with venv and ensurepip (Debian: python3-venv)"
[ "$(printf '%s\n' "${BASH_REMATCH[1]}.${BASH_REMATCH[2]}" "$BASE_PY" | sort -V | head -n 1)" \
  = "${BASH_REMATCH[1]}.${BASH_REMATCH[2]}" ] \
  || fail "$BASE has Python $BASE_PY; pyproject.toml requires-python is $NEED"
say "base $BASE ($BASE_NOTE): Python $BASE_PY, requires-python $NEED"

# -- 3. The wheelhouse ------------------------------------------------------------------------
PY=${PYTHON:-}
if [ -z "$PY" ]; then if [ -x .venv/bin/python ]; then PY=.venv/bin/python; else PY=python3; fi; fi
HOST_PY=$("$PY" -c 'import sys; print("%d.%d" % sys.version_info[:2])') || fail "no $PY"
[ "$HOST_PY" = "$BASE_PY" ] || fail "the wheelhouse is built with $PY (Python $HOST_PY), the " \
  "image has Python $BASE_PY: set PYTHON to a python$BASE_PY with pip"
"$PY" -m pip --version >/dev/null 2>&1 || fail "$PY has no pip (it builds the wheelhouse)"
# The runtime section of constraints.txt (what the Dockerfile installs), torch as its CPU build.
TORCH="torch==$(sed -n 's/^torch==//p' constraints.txt)+cpu"
[ "$TORCH" != "torch==+cpu" ] || fail "constraints.txt pins no torch"
sed -n '/^# -- runtime/,/^# -- dev/{/^[A-Za-z0-9]/p}' constraints.txt \
  | sed "s/^torch==.*/$TORCH/" >"$WORK/runtime.txt"
grep -qx "$TORCH" "$WORK/runtime.txt" || fail "constraints.txt has no runtime section with torch"
STAMP=$({ cat constraints.txt; echo "$TORCH $HOST_PY opendis==1.0"; } | sha256sum | cut -c1-16)
T=$(clock)
if [ "$(cat "$WHEELS/.stamp" 2>/dev/null)" = "$STAMP" ]; then
  WHEELS_NOTE=cached
else
  say "building $WHEELS with $PY -m pip wheel (log: $WORK/wheelhouse.log)"
  rm -rf "$WORK/wheelhouse"
  HINT="for the CPU build of torch, give pip a source: PIP_FIND_LINKS=DIR-WITH-THE-WHEEL or \
PIP_EXTRA_INDEX_URL=https://download.pytorch.org/whl/cpu" \
    logged wheelhouse 1200 "$PY" -m pip wheel --progress-bar off -w "$WORK/wheelhouse" \
    -c constraints.txt -r "$WORK/runtime.txt"
  logged wheelhouse-opendis 300 "$PY" -m pip wheel --progress-bar off --no-deps \
    -w "$WORK/wheelhouse" "opendis==1.0"
  WHEELS_NOTE="built in $(since "$T") s"
fi
[ "$WHEELS_NOTE" = cached ] || { rm -rf "$WHEELS"; mv "$WORK/wheelhouse" "$WHEELS"; }
shopt -s nullglob
torch_wheels=("$WHEELS"/torch-*.whl) cuda_wheels=("$WHEELS"/nvidia_* "$WHEELS"/triton-*)
shopt -u nullglob
if ! { [ "${#torch_wheels[@]}" = 1 ] && [[ "${torch_wheels[0]}" == *+cpu-* ]] \
        && [ "${#cuda_wheels[@]}" = 0 ]; }; then
  fail "$WHEELS must hold one CPU torch wheel and no CUDA one: ${torch_wheels[*]} ${cuda_wheels[*]}"
fi
echo "$STAMP" >"$WHEELS/.stamp"
say "wheelhouse $WHEELS ($WHEELS_NOTE): $(du -sm "$WHEELS" | cut -f1) MB, $(basename "${torch_wheels[0]}")"

# -- 4. The image, offline --------------------------------------------------------------------
export ACS_BASE_IMAGE=$BASE ACS_PIP_OFFLINE=1  # compose.yaml's build args, should it build
old_image=$("$DOCKER" image inspect -f '{{.Id}}' "$IMAGE" 2>/dev/null || true)
old_deps=$("$DOCKER" image inspect -f '{{.Id}}' "$DEPS_IMAGE" 2>/dev/null || true)
BUILD=(env DOCKER_BUILDKIT=0 "$DOCKER" build --network none --build-arg "BASE_IMAGE=$BASE"
       --build-arg PIP_OFFLINE=1)
T=$(clock)
say "building $IMAGE offline (docker build --network none; log: $WORK/build.log)"
logged build-deps "$BUILD_TIMEOUT" "${BUILD[@]}" --target deps -t "$DEPS_IMAGE" .
DEPS_S=$(since "$T")
T=$(clock)
logged build "$BUILD_TIMEOUT" "${BUILD[@]}" -t "$IMAGE" .
BUILD_S=$(since "$T")
for old in "$old_image" "$old_deps"; do  # the images these builds replaced, if now untagged
  if [ -n "$old" ] && [ -z "$("$DOCKER" image inspect -f '{{join .RepoTags ","}}' "$old" 2>/dev/null)" ]; then
    "$DOCKER" image rm "$old" >/dev/null 2>&1 || true
  fi
done
SIZE_MB=$(( $("$DOCKER" image inspect -f '{{.Size}}' "$IMAGE") / 1000000 ))
say "image $IMAGE: $SIZE_MB MB; dependencies stage $DEPS_S s, the rest $BUILD_S s"
summary_build() {
  [ "$APT_S" = 0 ] || say "apt-get      ${missing[*]} installed in $APT_S s"
  say "base image   $BASE ($BASE_NOTE)"
  say "wheelhouse   $WHEELS_NOTE"
  say "image build  $(awk -v a="$DEPS_S" -v b="$BUILD_S" 'BEGIN { print a + b }') s" \
    "(dependencies $DEPS_S s, project $BUILD_S s); image $SIZE_MB MB"
}
if [ "$BUILD_ONLY" = 1 ]; then
  summary_build
  say "passed (--build-only) in $(since "$START") s"
  exit 0
fi

# -- 5. The three profiles in containers ------------------------------------------------------
free_port() { "$PY" -c 'import socket; s = socket.socket(); s.bind(("", 0)); print(s.getsockname()[1])'; }
export ACS_RUNS_DIR=./$RUNS ACS_HOST_PORT ACS_UID ACS_GID
ACS_HOST_PORT=$(free_port)
# Not root: the services run as the host user (compose.yaml's user:), or as the image's own
# user 1000 when the host user is root; whatever they write must then be that user's.
ACS_UID=${ACS_UID:-$(id -u)} ACS_GID=${ACS_GID:-$(id -g)}
if [ "$ACS_UID" = 0 ]; then ACS_UID=1000 ACS_GID=1000; fi
# (commands as arrays, not functions: `timeout` in logged runs programs only)
DOWN=("${COMPOSE[@]}" --profile main --profile train --profile eval down --remove-orphans -t 10)
IN_IMAGE=("$DOCKER" run --rm --network none --user "$ACS_UID:$ACS_GID"
          -v "$PWD/$RUNS:/app/runs"                                   # runs and compose.yaml
          -v "$PWD/compose.yaml:/app/compose.yaml:ro" "$IMAGE")       # mounted in the image
# up NAME SERVICE [--profile P]: run the profile until SERVICE exits; its status is up's.
up() {
  local name=$1 service=$2 limit=$3 t
  shift 3
  t=$(clock)
  PROJECT_UP=1
  say "$name: compose $* up, until $service exits (log: $WORK/$name.log)"
  logged "$name" "$limit" "${COMPOSE[@]}" "$@" up --no-build --no-color \
    --exit-code-from "$service"
  logged "$name-down" 120 "${DOWN[@]}"
  PROJECT_UP=0
  printf -v "${name^^}_S" '%s' "$(since "$t")"
  say "$name: up and down in $(since "$t") s"
}
check() {  # check NAME PYTHON-CODE: run the code in the image; it exits non-zero on a problem
  logged "check-$1" 120 "${IN_IMAGE[@]}" python -c "$2"
}

logged down-before 120 "${DOWN[@]}"  # what an interrupted earlier run may have left
rm -rf "$RUNS" && mkdir -p "$RUNS"
[ "$(id -u)" != 0 ] || chown "$ACS_UID:$ACS_GID" "$RUNS"
image_uid=$("$DOCKER" run --rm --network none "$IMAGE" id -u)
[ "$image_uid" != 0 ] || fail "$IMAGE runs as root by default (the Dockerfile's USER)"

up main evaluator "$MAIN_TIMEOUT"
check main '
import json, sys, yaml
command = yaml.safe_load(open("compose.yaml"))["services"]["evaluator"]["command"]
asked = int(command[command.index("--episodes") + 1])
got = json.load(open("runs/compose-eval.json"))["episodes"]
if got != asked:
    sys.exit(f"runs/compose-eval.json has {got} episodes, {asked} asked for")
print("compose-check-main:", got)'
logged verify 120 "${IN_IMAGE[@]}" acs-replay --verify runs/compose.rrd

# The trainer stops after ACS_TRAIN_MINUTES from its own start, whenever its agent begins to
# act; a minute leaves room for a slow container start on a busy machine.
export ACS_TRAIN_MINUTES=1 ACS_TRAIN_ALGO=maddpg ACS_TRAIN_WORLDS=4 \
  ACS_TRAIN_SET=warmup_steps=100,batch_size=32,buffer_size=2000
up train trainer "$TRAIN_TIMEOUT" --profile train
check train '
from agents.learn.checkpoint import load_checkpoint
ckpt = load_checkpoint("runs/train/policy.pt")
assert ckpt.learner.updates > 0, "the checkpoint has no updates"
print("compose-check-train:", ckpt.learner.updates, "updates")'

export ACS_CHECKPOINT=runs/train/policy.pt ACS_EVAL_EPISODES=8
up eval eval-evaluator "$EVAL_TIMEOUT" --profile eval
check eval '
import json, sys
got, asked = json.load(open("runs/eval.json"))["episodes"], '"$ACS_EVAL_EPISODES"'
sys.exit(0 if got == asked else f"runs/eval.json has {got} episodes, {asked} asked for")'

foreign=$(find "$RUNS" ! -uid "$ACS_UID" -printf '%u %p\n' | head -n 5)
[ -z "$foreign" ] || fail "files in $RUNS not owned by uid $ACS_UID, as whom the services ran: $foreign"

left=$("$DOCKER" ps -aq --filter "label=com.docker.compose.project=$PROJECT")
nets=$("$DOCKER" network ls -q --filter "label=com.docker.compose.project=$PROJECT")
[ -z "$left$nets" ] || fail "compose down left containers/networks of $PROJECT: $left $nets"

summary_build
say "main profile   $MAIN_S s ($(sed -n 's/^compose-check-main: //p' "$WORK/check-main.log")" \
  "episodes evaluated, runs/compose.rrd verified)"
say "train profile  $TRAIN_S s ($(sed -n 's/^compose-check-train: //p' "$WORK/check-train.log"))"
say "eval profile   $EVAL_S s ($ACS_EVAL_EPISODES episodes of the checkpoint evaluated)"
say "users        image uid $image_uid; services as $ACS_UID:$ACS_GID, who own every file in $RUNS"
say "passed in $(since "$START") s; nothing of project $PROJECT is left running"
