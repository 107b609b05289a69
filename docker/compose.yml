# Pavlov with PostgreSQL:  docker compose -f docker/compose.yml up --build
# then open http://localhost:8000
services:
  db:
    image: postgres:16
    environment:
      POSTGRES_USER: pavlov
      POSTGRES_PASSWORD: pavlov
      POSTGRES_DB: pavlov
    volumes:
      - pgdata:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD", "pg_isready", "-U", "pavlov", "-d", "pavlov"]
      interval: 2s
      timeout: 3s
      retries: 30

  app:
    build:
      context: ..
      dockerfile: docker/Dockerfile
    command:
      - pavlov
      - serve
      - --db
      - postgresql+psycopg://pavlov:pavlov@db:5432/pavlov
      - --host
      - 0.0.0.0
      - --port
      - "8000"
    ports:
      - "8000:8000"
    depends_on:
      db:
        condition: service_healthy

volumes:
  pgdata:
