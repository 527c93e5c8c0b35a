-- Robots (docs/service.md#robots), as migrations/sqlite 0010 with PostgreSQL's
-- types: one row per registered robot, the registration as JSON text, the newest live state in
-- columns (written only when newer, in one conditional UPDATE, by any replica).
CREATE TABLE robots (
    id                      TEXT PRIMARY KEY,
    registration_json       TEXT NOT NULL,
    manufacturer            TEXT NOT NULL,
    serial_number           TEXT NOT NULL,
    soc                     DOUBLE PRECISION,
    state_of_health_pct     DOUBLE PRECISION,
    charging                BOOLEAN,
    driving                 BOOLEAN,
    operating_mode          TEXT,
    fatal_errors_json       TEXT,
    observed_at             TIMESTAMPTZ,
    header_id               BIGINT,
    received_at             TIMESTAMPTZ,
    connection              TEXT CHECK (connection IN ('ONLINE', 'OFFLINE', 'CONNECTIONBROKEN')),
    connection_received_at  TIMESTAMPTZ,
    speed_min_mps           DOUBLE PRECISION,
    speed_max_mps           DOUBLE PRECISION,
    start_charging          BOOLEAN,
    stop_charging           BOOLEAN,
    charging_blocking_type  TEXT CHECK (charging_blocking_type IN ('NONE', 'SOFT', 'HARD')),
    factsheet_received_at   TIMESTAMPTZ,
    last_error              TEXT,
    last_error_at           TIMESTAMPTZ,
    created_at              TIMESTAMPTZ NOT NULL,
    updated_at              TIMESTAMPTZ NOT NULL,
    UNIQUE (manufacturer, serial_number)
);

CREATE TABLE vda5050_unregistered (
    manufacturer     TEXT NOT NULL,
    serial_number    TEXT NOT NULL,
    first_seen_at    TIMESTAMPTZ NOT NULL,
    last_seen_at     TIMESTAMPTZ NOT NULL,
    messages         BIGINT NOT NULL,
    PRIMARY KEY (manufacturer, serial_number)
);
CREATE INDEX vda5050_unregistered_last_seen ON vda5050_unregistered (last_seen_at);
