-- Robots (docs/service.md#robots): one row per registered robot, with the
-- registration as JSON and the newest live state its VDA 5050 messages gave, in columns, so that
-- every replica sees it and a state is written only when newer (one conditional UPDATE).
CREATE TABLE robots (
    id                      TEXT PRIMARY KEY,      -- the client's id, as for fleet robots
    registration_json       TEXT NOT NULL,         -- the PUT body as normalised (vda5050, vehicle, degradation)
    manufacturer            TEXT NOT NULL,         -- VDA 5050 identity, copied from the registration
    serial_number           TEXT NOT NULL,
    -- The newest state (null before the first): the mapping of docs/service.md#vda-5050-listener.
    soc                     REAL,                  -- batteryState.batteryCharge / 100
    state_of_health_pct     REAL,                  -- batteryState.batteryHealth, when sent
    charging                INTEGER,               -- batteryState.charging (0/1)
    driving                 INTEGER,
    operating_mode          TEXT,
    fatal_errors_json       TEXT,                  -- JSON array of the FATAL errors' errorType
    observed_at             TEXT,                  -- the header's timestamp (the robot's clock)
    header_id               INTEGER,               -- the header's headerId: breaks ties of observed_at
    received_at             TEXT,                  -- the server's clock: staleness is measured on it
    -- The newest connection message, in arrival order.
    connection              TEXT CHECK (connection IN ('ONLINE', 'OFFLINE', 'CONNECTIONBROKEN')),
    connection_received_at  TEXT,
    -- The newest factsheet (null before the first).
    speed_min_mps           REAL,                  -- physicalParameters.speedMin, when above 0
    speed_max_mps           REAL,
    start_charging          INTEGER,               -- agvActions lists startCharging (0/1)
    stop_charging           INTEGER,
    charging_blocking_type  TEXT CHECK (charging_blocking_type IN ('NONE', 'SOFT', 'HARD')),
    factsheet_received_at   TEXT,
    -- Why the robot's last dropped message was dropped.
    last_error              TEXT,
    last_error_at           TEXT,
    created_at              TEXT NOT NULL,
    updated_at              TEXT NOT NULL,
    UNIQUE (manufacturer, serial_number)
);

-- VDA 5050 identities that sent messages while no robot was registered with them
-- (GET /vda5050/unregistered), so that an operator can register them.
CREATE TABLE vda5050_unregistered (
    manufacturer     TEXT NOT NULL,
    serial_number    TEXT NOT NULL,
    first_seen_at    TEXT NOT NULL,
    last_seen_at     TEXT NOT NULL,
    messages         INTEGER NOT NULL,
    PRIMARY KEY (manufacturer, serial_number)
);
CREATE INDEX vda5050_unregistered_last_seen ON vda5050_unregistered (last_seen_at);
