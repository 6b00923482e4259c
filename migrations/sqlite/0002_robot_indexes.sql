-- /v1/robots groups selections and outcomes by robot_id and takes COUNT,
-- MAX(created_at) and SUM(success) per robot. These covering indexes let
-- both GROUP BYs run from the index, in robot order, without reading the
-- tables (whose rows carry the large response and details texts).
CREATE INDEX selections_by_robot ON selections (robot_id, created_at);
CREATE INDEX outcomes_by_robot_activity ON outcomes (robot_id, success, created_at);
