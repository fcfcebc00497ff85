# One image for every COMETS-Z role; the role is the command: `docker run comets-z store --data /data`.
FROM python:3.11-slim

RUN apt-get update \
    && apt-get install -y --no-install-recommends libglib2.0-0 libgomp1 \
    && rm -rf /var/lib/apt/lists/*
WORKDIR /opt/comets-z
COPY pyproject.toml README.md ./
COPY bbcs bbcs
COPY geometry geometry
COPY aiip_core aiip_core
COPY service_layer service_layer
COPY uav_agents uav_agents
COPY aiip_services aiip_services
COPY ground_segment ground_segment
COPY evaluation evaluation
RUN pip install --no-cache-dir . && useradd --create-home comets && mkdir /data && chown comets /data
USER comets
# Every role is a Zenoh client of the router service; the mission is set per deployment.
ENV COMETS_ZENOH__MODE=client \
    COMETS_ZENOH__CONNECT='["tcp/router:7447"]' \
    COMETS_LOG=INFO
# The dashboard role listens on 8080.
EXPOSE 8080
ENTRYPOINT ["comets"]
CMD ["--help"]
