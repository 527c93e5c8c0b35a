-- A shift's outgoing VDA 5050 instantActions (docs/fleet.md §10), as migrations/sqlite 0012 with
-- PostgreSQL's types: one row per message, written in
-- the same transaction as the shift state whose time line renders it (a revision that becomes
-- current withdraws the unsent messages of the plan it replaces). Each replica's publisher claims
-- the due ones (one row, one claim: marked sent in the claiming transaction, then published, QoS 0),
-- and the robot's reported actionStatus is kept with the message.
CREATE TABLE vda5050_outgoing (
    shift_id          TEXT NOT NULL REFERENCES shifts (id) ON DELETE CASCADE,
    action_id         TEXT NOT NULL,         -- the one action's actionId
    revision          BIGINT NOT NULL,       -- the revision that last rendered it
    robot             TEXT NOT NULL,         -- the fleet robot's id
    manufacturer      TEXT NOT NULL,         -- the topic's manufacturer and serialNumber
    serial_number     TEXT NOT NULL,
    action_type       TEXT NOT NULL,         -- startCharging or stopCharging
    send_at           TIMESTAMPTZ NOT NULL,
    stop_soc          DOUBLE PRECISION,      -- stopCharging: the live SOC that sends it early
    charge_start_at   TIMESTAMPTZ,           -- stopCharging: its charge's start
    message_json      TEXT NOT NULL,         -- the instantActions; headerId and timestamp set on sending
    status            TEXT NOT NULL CHECK (status IN ('pending', 'sent', 'withdrawn', 'expired')),
    claimed_by        TEXT,                  -- the replica that sent it
    sent_at           TIMESTAMPTZ,
    header_id         BIGINT,
    early             BOOLEAN NOT NULL DEFAULT FALSE,
    action_status     TEXT,                  -- the robot's actionStates[].actionStatus
    action_status_at  TIMESTAMPTZ,           -- the timestamp of the state that reported it
    PRIMARY KEY (shift_id, action_id)
);
CREATE INDEX vda5050_outgoing_due ON vda5050_outgoing (status, send_at);
CREATE INDEX vda5050_outgoing_action ON vda5050_outgoing (action_id);

-- The headerId of the last message sent on each instantActions topic (counting up per topic).
CREATE TABLE vda5050_topics (
    topic             TEXT PRIMARY KEY,
    header_id         BIGINT NOT NULL
);
