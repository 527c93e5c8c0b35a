#!/usr/bin/env bash
# A throwaway PostgreSQL server in a folder of its own, on a loopback port: for the
# tests (tests/common/postgres.rs), the load benchmark and `make run-postgres`.
# Needs Debian's postgresql package (scripts/install-deps.sh installs it); no system
# service is used or started.
#
#   pg-throwaway.sh start DIR PORT [SETTING=VALUE ...]
#       initdb in DIR (once), then start on 127.0.0.1:PORT; prints the URL of the
#       `postgres` database, postgres://amr:amr@127.0.0.1:PORT/postgres
#   pg-throwaway.sh stop DIR [fast|immediate]    stop the server (default fast)
#   pg-throwaway.sh url DIR                       print the URL again
#
# initdb and postgres refuse to run as root: as root, the folder is given to the
# `postgres` user and the server runs as that user.
set -euo pipefail

cmd=${1:?usage: pg-throwaway.sh start|stop|url DIR [PORT]}
dir=${2:?folder}
# Absolute: the server resolves its socket folder (-k) from inside its data folder.
case "$dir" in /*) ;; *) dir="$(pwd)/$dir" ;; esac
user=amr
password=amr

bindir=""
for d in $(ls -d /usr/lib/postgresql/*/bin 2>/dev/null | sort -V -r); do
  if [ -x "$d/initdb" ]; then bindir=$d; break; fi
done
if [ -z "$bindir" ] && command -v pg_config >/dev/null 2>&1; then bindir=$(pg_config --bindir); fi
if [ -z "$bindir" ] || [ ! -x "$bindir/initdb" ]; then
  echo "pg-throwaway: no PostgreSQL server binaries (install Debian's postgresql: scripts/install-deps.sh)" >&2
  exit 2
fi

as_owner() {
  if [ "$(id -u)" -eq 0 ]; then
    runuser -u postgres -- "$@"
  else
    "$@"
  fi
}

case "$cmd" in
  start)
    port=${3:?port}
    shift 3
    mkdir -p "$dir"
    if [ "$(id -u)" -eq 0 ]; then chown postgres:postgres "$dir"; fi
    chmod 700 "$dir"
    if [ ! -f "$dir/data/PG_VERSION" ]; then
      pwfile="$dir/pwfile"
      printf '%s\n' "$password" >"$pwfile"
      if [ "$(id -u)" -eq 0 ]; then chown postgres:postgres "$pwfile"; fi
      as_owner "$bindir/initdb" -D "$dir/data" -U "$user" --pwfile="$pwfile" \
        --auth-local=scram-sha-256 --auth-host=scram-sha-256 -E UTF8 --locale=C.UTF-8 \
        >"$dir/initdb.log" 2>&1 || { cat "$dir/initdb.log" >&2; exit 1; }
      rm -f "$pwfile"
    fi
    opts="-k $dir -c listen_addresses=127.0.0.1 -p $port -c max_connections=200"
    for setting in "$@"; do opts="$opts -c $setting"; done
    echo "$port" >"$dir/port"
    if [ "$(id -u)" -eq 0 ]; then chown postgres:postgres "$dir/port"; fi
    as_owner "$bindir/pg_ctl" -D "$dir/data" -l "$dir/server.log" -w -t 60 -o "$opts" start \
      >/dev/null || { tail -n 20 "$dir/server.log" >&2; exit 1; }
    echo "postgres://$user:$password@127.0.0.1:$port/postgres"
    ;;
  stop)
    mode=${3:-fast}
    if [ -f "$dir/data/postmaster.pid" ]; then
      as_owner "$bindir/pg_ctl" -D "$dir/data" -m "$mode" -w -t 60 stop >/dev/null
    fi
    ;;
  url)
    echo "postgres://$user:$password@127.0.0.1:$(cat "$dir/port")/postgres"
    ;;
  *)
    echo "pg-throwaway: unknown command $cmd" >&2
    exit 2
    ;;
esac
